#!/usr/bin/env python3
"""Online trees outside odegrud: LightGBM on per-hour features (YAIB's recipe) against
odegrud's online GRU-D, paired on the same test label rows (issue 36's moonshot question).

odegrud's own `gbdt` does not predict online yet (docs/online.md), so this script builds the
trees' side in Python from the raw set-a files:

* features at label hour h read only the events strictly before h (the hourly bins 0..h-1,
  the causal rule of docs/online.md): per variable the expanding count, mean, min and max,
  the last value and the hours since it, and the mean, min and max over the last 6 and the
  last 24 hours; Age, Gender, Height and ICUType as statics; and h itself;
* the label rows are odegrud's (`odegrud labels`), the train / val / test membership of each
  fold is odegrud's (`odegrud features --fold K` of the stay-level config: the online index
  sets are the same splits, filtered to stays with rows);
* LightGBM with the parameters of configs/mortality/gbdt.yaml (untuned, as GRU-D's config
  is), early stopping on the validation stays, one booster per (fold, seed);
* the comparison: AUROC and AUPRC pooled over every test label row of the five folds, per
  seed, then the mean over seeds; the interval of the difference by a paired bootstrap over
  test stays (a stay's rows move together), 1000 draws.

Usage: online_trees.py PROBLEM SET_A_TAR_GZ LABELS_CSV SPLITS_DIR RUNS_DIR ENTRY SEEDS
  SPLITS_DIR holds fold{K}.csv (`odegrud features` output; only record_id and split are read);
  RUNS_DIR holds PROBLEM-ENTRY-fold{K}-seed{S}/predictions.csv (a folder of run folders such as
  checkpoints/) or PROBLEM/ENTRY/fold{K}-seed{S}/predictions.csv.gz (results/online/runs/, the
  committed copies). Writes markdown to stdout.
  TREES_CACHE (environment, optional): a folder where each booster's test predictions are kept,
  named by a SHA-256 of everything that determines them (the training, validation and test
  rows' features and labels, the parameters, the seed, LightGBM's version), so that pairing
  a second sequence model against the same trees reuses them instead of training again; a
  changed input gives another name, never a stale file.
"""
import collections
import csv
import gzip
import hashlib
import os
import sys
import tarfile
import time

import lightgbm as lgb
import numpy as np

HOURS = 48
STATICS = ["Age", "Gender", "Height", "ICUType"]
WINDOWS = [6, 24]
PARAMS = dict(objective="binary", metric="auc", learning_rate=0.03, num_leaves=15, max_depth=4,
              min_data_in_leaf=20, min_sum_hessian_in_leaf=3.0, feature_fraction=0.6,
              bagging_fraction=0.8, bagging_freq=1, lambda_l2=0.0, deterministic=True,
              force_row_wise=True, num_threads=2, verbosity=-1)
NUM_ITERATIONS, EARLY_STOPPING = 1000, 50


def read_records(tar_path):
    """{record id: (statics {name: value}, [(minute, variable, value)])}; -1 and negative values are missing."""
    records = {}
    with tarfile.open(tar_path) as tar:
        for member in tar:
            if not (member.isfile() and member.name.endswith(".txt")):
                continue
            rid, statics, events = None, {}, []
            for line in tar.extractfile(member).read().decode().splitlines()[1:]:
                stamp, name, value = line.split(",")
                value = float(value)
                if name == "RecordID":
                    rid = int(value)
                elif name in STATICS:
                    if value >= 0:
                        statics[name] = value
                elif name and value >= 0:
                    hh, mm = map(int, stamp.split(":"))
                    events.append((hh * 60 + mm, name, value))
            records[rid] = (statics, events)
    return records


def hourly_bins(records, ids, variables):
    """Per (stay, hour bin, variable): count, sum, min, max, last value, minute of the last value."""
    shape = (len(ids), HOURS, len(variables))
    cnt, tot = np.zeros(shape), np.zeros(shape)
    mn, mx = np.full(shape, np.inf), np.full(shape, -np.inf)
    last, last_min = np.full(shape, np.nan), np.full(shape, np.nan)
    col = {v: j for j, v in enumerate(variables)}
    for i, rid in enumerate(ids):
        for minute, name, value in sorted(records[rid][1]):
            b = minute // 60
            if b >= HOURS:  # events at 48:00 are read by no label hour (h <= 48 reads bins < h)
                continue
            j = col[name]
            cnt[i, b, j] += 1
            tot[i, b, j] += value
            mn[i, b, j] = min(mn[i, b, j], value)
            mx[i, b, j] = max(mx[i, b, j], value)
            last[i, b, j], last_min[i, b, j] = value, minute
    return cnt, tot, mn, mx, last, last_min


def forward_fill(a):
    """NaN-aware forward fill along axis 1."""
    out = a.copy()
    for b in range(1, out.shape[1]):
        out[:, b] = np.where(np.isnan(out[:, b]), out[:, b - 1], out[:, b])
    return out


def window_extreme(a, w, fn, empty):
    """fn over bins b-w+1..b for every bin b (axis 1)."""
    out = a.copy()
    for k in range(1, w):
        shifted = np.full_like(a, empty)
        shifted[:, k:] = a[:, :-k]
        out = fn(out, shifted)
    return out


def hour_features(records, ids, variables):
    """[stay, label hour index h-1, feature] for label hours 1..48, and the feature names."""
    cnt, tot, mn, mx, last, last_min = hourly_bins(records, ids, variables)
    c_cnt, c_tot = cnt.cumsum(1), tot.cumsum(1)
    feats, names = [], []

    def add(name, a):
        feats.append(a.astype(np.float32))
        names.extend(f"{v}.{name}" for v in variables)

    with np.errstate(invalid="ignore", divide="ignore"):
        add("count", c_cnt)
        add("mean", np.where(c_cnt > 0, c_tot / c_cnt, np.nan))
        add("min", np.where(c_cnt > 0, np.minimum.accumulate(mn, 1), np.nan))
        add("max", np.where(c_cnt > 0, np.maximum.accumulate(mx, 1), np.nan))
        add("last", forward_fill(last))
        hour_end = (np.arange(HOURS) + 1.0)[None, :, None]
        add("hours_since_last", hour_end - forward_fill(last_min) / 60.0)
        for w in WINDOWS:
            w_cnt = c_cnt.copy()
            w_tot = c_tot.copy()
            w_cnt[:, w:] -= c_cnt[:, :-w]
            w_tot[:, w:] -= c_tot[:, :-w]
            add(f"mean_{w}h", np.where(w_cnt > 0.5, w_tot / np.maximum(w_cnt, 1), np.nan))
            add(f"min_{w}h", np.where(w_cnt > 0.5, window_extreme(mn, w, np.minimum, np.inf), np.nan))
            add(f"max_{w}h", np.where(w_cnt > 0.5, window_extreme(mx, w, np.maximum, -np.inf), np.nan))
    statics = np.array([[records[r][0].get(s, np.nan) for s in STATICS] for r in ids], dtype=np.float32)
    feats.append(np.repeat(statics[:, None, :], HOURS, 1))
    names.extend(STATICS)
    feats.append(np.broadcast_to((np.arange(HOURS) + 1.0)[None, :, None], (len(ids), HOURS, 1)).astype(np.float32))
    names.append("hour")
    return np.concatenate(feats, 2), names


def open_predictions(runs_dir, problem, entry, fold, seed):
    """A run folder's predictions.csv (checkpoints/ layout) or the committed copy
    (results/online/runs/PROBLEM/ENTRY/foldK-seedS/predictions.csv.gz)."""
    folder = f"{runs_dir}/{problem}-{entry}-fold{fold}-seed{seed}/predictions.csv"
    if os.path.exists(folder):
        return open(folder, newline="")
    return gzip.open(f"{runs_dir}/{problem}/{entry}/fold{fold}-seed{seed}/predictions.csv.gz", "rt", newline="")


def auroc(y, p):
    order = np.argsort(p, kind="mergesort")
    p_sorted, y_sorted = p[order], y[order]
    ranks = np.empty(len(p))
    # mid-ranks of ties
    _, first, counts = np.unique(p_sorted, return_index=True, return_counts=True)
    mid = first + (counts + 1) / 2.0
    ranks[order] = np.repeat(mid, counts)
    n_pos = y.sum()
    n_neg = len(y) - n_pos
    return (ranks[y == 1].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)


def auprc(y, p):
    order = np.argsort(-p, kind="mergesort")
    y_sorted = y[order]
    tp = np.cumsum(y_sorted)
    precision = tp / np.arange(1, len(y) + 1)
    return float((precision * y_sorted).sum() / y_sorted.sum())


def onset_alarms(times, labels, probs, records, fraction=0.05, window=6.0, last_hour=48.0):
    """odegrud's event-level figure (src/train/online_metrics.rs): at the threshold above which
    `fraction` of all rows lie, the onsets inside the labelled hours (a stay whose rows stop on
    a positive row before the last hour: the onset is the next hour) with an alarm in the
    `window` hours before them, and the median lead from the first such alarm."""
    ordered = np.sort(probs)
    threshold = ordered[min(int(np.floor((1 - fraction) * len(ordered))), len(ordered) - 1)]
    onsets, leads = 0, []
    order = np.lexsort((times, records))
    spans = np.split(order, np.flatnonzero(np.diff(records[order])) + 1)
    for span in spans:
        last = span[-1]
        if labels[last] != 1 or times[last] >= last_hour:
            continue
        onsets += 1
        onset = times[last] + 1.0
        alarmed = [i for i in span if times[i] >= onset - window and probs[i] >= threshold]
        if alarmed:
            leads.append(onset - times[alarmed[0]])
    return len(leads) / onsets, (float(np.median(leads)) if leads else float("nan"))


def trained_predictions(X, y, names, tr, va, te, seed):
    """One booster's test predictions and best iteration, trained here or read from
    TREES_CACHE (see the module's docstring)."""
    cache = os.environ.get("TREES_CACHE")
    path = None
    if cache:
        h = hashlib.sha256()
        for a in (X[tr], y[tr], X[va], y[va], X[te]):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr((sorted(PARAMS.items()), NUM_ITERATIONS, EARLY_STOPPING, seed, names, lgb.__version__)).encode())
        path = os.path.join(cache, h.hexdigest() + ".npy")
        if os.path.exists(path):
            saved = np.load(path)
            return saved[1:], int(saved[0])
    booster = lgb.train(dict(PARAMS, seed=seed), lgb.Dataset(X[tr], y[tr], feature_name=names),
                        NUM_ITERATIONS, valid_sets=[lgb.Dataset(X[va], y[va], feature_name=names)],
                        callbacks=[lgb.early_stopping(EARLY_STOPPING, first_metric_only=True, verbose=False)])
    p = booster.predict(X[te], num_iteration=booster.best_iteration)
    if path:
        os.makedirs(cache, exist_ok=True)
        tmp = f"{path}.tmp-{os.getpid()}.npy"
        np.save(tmp, np.concatenate([[booster.best_iteration], p]))
        os.replace(tmp, path)
    return p, booster.best_iteration


def main(problem, tar_path, labels_path, splits_dir, runs_dir, entry, seeds):
    seeds = [int(s) for s in seeds.split()]
    t0 = time.time()
    records = read_records(tar_path)
    rows = list(csv.DictReader(open(labels_path)))
    label_col = next(c for c in rows[0] if c.startswith("label_"))
    task = label_col[len("label_"):]
    ids = sorted(records)
    index = {r: i for i, r in enumerate(ids)}
    variables = sorted({name for r in ids for _, name, _ in records[r][1]})
    feats, names = hour_features(records, ids, variables)
    stay = np.array([index[int(r["record_id"])] for r in rows])
    hour = np.array([float(r["time"]) for r in rows])
    if np.any(hour != np.round(hour)) or hour.min() < 1 or hour.max() > HOURS:
        sys.exit("label times must be whole hours 1..48")
    y = np.array([int(float(r[label_col])) for r in rows])
    X = feats[stay, hour.astype(int) - 1]
    t_feat = time.time() - t0
    record_of_row = np.array([int(r["record_id"]) for r in rows])

    trees = {s: {} for s in seeds}  # seed -> {(record, hour): prob}
    seq = {s: {} for s in seeds}
    fold_of = {}
    trees_seconds, best_iters = 0.0, []
    onset_task = task.startswith("aki")
    alarms = {"gbdt": [], entry: []}  # per (fold, seed): (share of onsets alarmed, median lead)
    for k in range(5):
        split = {int(r["record_id"]): r["split"] for r in csv.DictReader(open(f"{splits_dir}/fold{k}.csv"))}
        part = np.array([split[r] for r in record_of_row])
        tr, va, te = part == "train", part == "val", part == "test"
        for r in record_of_row[te]:
            fold_of[int(r)] = k
        for s in seeds:
            t1 = time.time()
            p, best_iteration = trained_predictions(X, y, names, tr, va, te, s)
            trees_seconds += time.time() - t1
            best_iters.append(best_iteration)
            trees[s].update(zip(zip(record_of_row[te].tolist(), hour[te].tolist()), p.tolist()))
            seq_run = {}
            with open_predictions(runs_dir, problem, entry, k, s) as f:
                for r in csv.DictReader(f):
                    seq_run[(int(r["record_id"]), float(r["time"]))] = float(r[f"prob_{task}"])
            seq[s].update(seq_run)
            if onset_task:
                q = np.array([seq_run.get(key, np.nan) for key in zip(record_of_row[te].tolist(), hour[te].tolist())])
                alarms["gbdt"].append(onset_alarms(hour[te], y[te], p, record_of_row[te]))
                alarms[entry].append(onset_alarms(hour[te], y[te], q, record_of_row[te]))
    keys = sorted(trees[seeds[0]])
    for s in seeds:
        if set(seq[s]) != set(keys):
            sys.exit(f"{entry} seed {s}: its test rows differ from the label rows' test rows ({len(seq[s])} against {len(keys)})")
    label = dict(zip(zip(record_of_row.tolist(), hour.tolist()), y.tolist()))
    yk = np.array([label[key] for key in keys])
    rec = np.array([key[0] for key in keys])
    P = {("gbdt", s): np.array([trees[s][key] for key in keys]) for s in seeds}
    P.update({(entry, s): np.array([seq[s][key] for key in keys]) for s in seeds})

    def scores(mask_idx):
        out = {}
        for m in ("gbdt", entry):
            out[m] = (np.mean([auroc(yk[mask_idx], P[(m, s)][mask_idx]) for s in seeds]),
                      np.mean([auprc(yk[mask_idx], P[(m, s)][mask_idx]) for s in seeds]))
        return out

    everything = np.arange(len(keys))
    point = scores(everything)
    stays = np.unique(rec)
    rows_of = collections.defaultdict(list)
    for i, r in enumerate(rec):
        rows_of[r].append(i)
    rows_of = {r: np.array(v) for r, v in rows_of.items()}
    rng = np.random.default_rng(0)
    diffs_auroc, diffs_auprc = [], []
    for _ in range(1000):
        draw = np.concatenate([rows_of[r] for r in rng.choice(stays, len(stays))])
        b = scores(draw)
        diffs_auroc.append(b[entry][0] - b["gbdt"][0])
        diffs_auprc.append(b[entry][1] - b["gbdt"][1])
    lo, hi = np.percentile(diffs_auroc, [2.5, 97.5])
    lo_p, hi_p = np.percentile(diffs_auprc, [2.5, 97.5])
    d = point[entry][0] - point["gbdt"][0]
    d_p = point[entry][1] - point["gbdt"][1]
    print(f"| {problem} | {len(keys)} rows, {len(stays)} stays, {int(yk.sum())} positive | "
          f"{point[entry][0]:.4f} | {point['gbdt'][0]:.4f} | {d:+.4f} [{lo:+.4f}, {hi:+.4f}] | "
          f"{point[entry][1]:.4f} | {point['gbdt'][1]:.4f} | {d_p:+.4f} [{lo_p:+.4f}, {hi_p:+.4f}] |")
    if onset_task:
        for m in (entry, "gbdt"):
            share = np.mean([a[0] for a in alarms[m]])
            lead = np.median([a[1] for a in alarms[m]])
            print(f"{problem}, {m}: at the threshold above which 5% of a run's test rows lie, {100 * share:.1f}% of the "
                  f"onsets inside the 48 hours had an alarm in the 6 hours before them, median lead {lead:.1f} h "
                  f"(the mean share and the median of the runs' medians over {len(alarms[m])} runs).", file=sys.stderr)
    print(f"\n{problem}: {X.shape[1]} features per row; features for {len(rows)} label rows in {t_feat:.1f} s "
          f"(reading set-a included); {len(seeds) * 5} boosters in {trees_seconds:.0f} s, best iterations "
          f"median {int(np.median(best_iters))} (min {min(best_iters)}, max {max(best_iters)}; cap {NUM_ITERATIONS}).",
          file=sys.stderr)


if __name__ == "__main__":
    if len(sys.argv) != 8:
        sys.exit(__doc__)
    main(*sys.argv[1:])
