#!/usr/bin/env bash
# Reference check of odegrud's gradient-boosted trees (`kind: gbdt`: LightGBM 4.7.0 through
# its C API (lightgbm3-sys; prediction through lightgbm3)) against Python's lightgbm 4.7.0,
# the same C++ library, and an untuned XGBoost baseline. Per fold it trains odegrud's GBDT,
# writes the features odegrud computed for that fold, and runs scripts/gbdt_reference.py on
# them, which
#   * trains Python LightGBM with exactly the parameters of the run's resolved config.yaml
#     (its `model:` keys but `kind`, plus objective=binary, metric=auc, seed, deterministic,
#     force_row_wise, num_threads, verbosity=-1) on split=train, early stopping on split=val,
#     predicts split=test with the best iteration, and compares with odegrud's
#     predictions.csv record by record (max |dp|) and by test AUROC;
#   * trains XGBoost (400 trees, depth 4, lr 0.03, subsample 0.8, colsample 0.6,
#     min_child_weight 3, hist, NaN missing) on train+val and scores the test fold.
# It writes results/gbdt_reference_PROBLEM.md and exits non-zero when, for any fold and
# task, odegrud's and Python's test AUROC differ by more than 0.005 (fold noise is ~0.02).
#
# Usage: scripts/gbdt_reference.sh [PROBLEM] [FOLDS] [SEED]
#            (defaults: mortality "0 1 2 3 4" 0), e.g. scripts/gbdt_reference.sh multitask "0 1" 3
# Environment: ODEGRUD (default target/release/odegrud; build it with `cargo build --release`),
#              OUT     (default /tmp/gbdt_reference: run folders and feature CSVs),
#              VENV    (default .venv-gbdt; made on the first call),
#              PHYSIONET_DIR (default ../shared/data/physionet2012, see scripts/common.sh),
#              TOL     (default 0.005: the largest AUROC difference that passes),
#              DTYPE   (default float32, as odegrud hands LightGBM its features (f32); the
#                       CSV must hold them round-trip exact, e.g. Rust's `{}` of an f32).
# Time: the first call makes the venv (pip: lightgbm, xgboost with its ~300 MB NCCL wheel,
# numpy, pandas, scikit-learn, pyyaml; about a minute, 1.1 GB). Then per fold odegrud's
# training and feature extraction, and seconds of Python per task (one LightGBM and one
# XGBoost booster; 5 folds of a 2000-record, 50-feature stand-in took 15 s on 2 busy cores).
# A finished run folder (summary.json present) is reused, not retrained.
set -euo pipefail
cd "$(dirname "$0")/.."
problem=${1:-mortality}
folds=${2:-"0 1 2 3 4"}
seed=${3:-0}
VENV=${VENV:-.venv-gbdt}
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-/tmp/gbdt_reference}
TOL=${TOL:-0.005}
DTYPE=${DTYPE:-float32}
PYTHON=${PYTHON:-python3}
source scripts/common.sh

# 1. The venv, once. Pinned: the two libraries whose numbers we report; the rest as PyPI has them
#    (their versions go into the report's header).
specs=(lightgbm==4.7.0 xgboost==3.2.0 numpy pandas scikit-learn pyyaml)
venv_ok() {
    [ -x "$VENV/bin/python" ] && "$VENV/bin/python" - <<'PY' 2>/dev/null
import lightgbm, xgboost, numpy, pandas, sklearn, yaml
assert lightgbm.__version__ == "4.7.0" and xgboost.__version__ == "3.2.0"
PY
}
if ! venv_ok; then
    start=$(date +%s)
    echo "making the venv $VENV (${specs[*]})..." >&2
    [ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
    # Keep the venv out of git without editing the repository's .gitignore
    # (python >= 3.13 does the same by itself).
    [ -f "$VENV/.gitignore" ] || echo '*' > "$VENV/.gitignore"
    PIP=("$VENV/bin/python" -m pip --disable-pip-version-check --no-cache-dir)
    "${PIP[@]}" install --quiet --upgrade pip
    "${PIP[@]}" install --quiet "${specs[@]}"
    venv_ok || { echo "error: $VENV does not import lightgbm 4.7.0 and xgboost 3.2.0 after pip install" >&2; exit 1; }
    echo "venv: $VENV, $(du -sh "$VENV" | cut -f1), set up in $(( $(date +%s) - start )) s" >&2
fi

# 2. The binary and the config.
if [ ! -x "$ODEGRUD" ]; then
    echo "error: no odegrud binary at $ODEGRUD: run \`cargo build --release\` first (or set ODEGRUD=/path/to/odegrud)" >&2
    exit 1
fi
config=configs/$problem/gbdt.yaml
[ -f "$config" ] || { echo "error: no config $config (problems with a gbdt config: $(ls configs/*/gbdt.yaml 2>/dev/null | cut -d/ -f2 | tr '\n' ' '))" >&2; exit 1; }
mkdir -p "$OUT" results

# 3-4. Per fold: odegrud's run (reused when finished) and the features it computed.
cases=()
for k in $folds; do
    run=$OUT/$problem-gbdt-fold$k-seed$seed
    log=$OUT/train-$problem-fold$k-seed$seed.log
    if [ -f "$run/summary.json" ]; then
        echo "fold $k: reusing the finished run $run" >&2
    else
        echo "fold $k: odegrud train (log: $log)..." >&2
        if ! "$ODEGRUD" train --config "$config" --fold "$k" --seed "$seed" --out "$OUT" >"$log" 2>&1; then
            # `train` refuses a run folder that exists; the folder it names is the one to reuse.
            named=$(sed -n 's/^run folder: //p' "$log" | tail -n 1)
            if [ -n "$named" ] && [ -f "$named/summary.json" ]; then
                run=$named
                echo "fold $k: train refused ($(grep -m1 -i 'error' "$log" || true)); reusing $run" >&2
            else
                tail -n 20 "$log" >&2
                echo "error: odegrud train failed for fold $k (log: $log)" >&2
                exit 1
            fi
        fi
    fi
    # A run named by output.run_name lands elsewhere: follow what `train` printed.
    named=$(sed -n 's/^run folder: //p' "$log" 2>/dev/null | tail -n 1 || true)
    if [ ! -f "$run/summary.json" ] && [ -n "$named" ]; then run=$named; fi
    for f in config.yaml summary.json predictions.csv; do
        [ -f "$run/$f" ] || { echo "error: $run/$f is missing (is $run a finished gbdt run?)" >&2; exit 1; }
    done
    features=$OUT/features-$problem-fold$k.csv
    echo "fold $k: odegrud features -> $features" >&2
    "$ODEGRUD" features --config "$config" --fold "$k" --out "$features" >&2
    cases+=(--case "$k" "$run" "$features")
done

# 5. The comparison, the table and the verdict (the exit status).
commit=$(git rev-parse --short HEAD)
git diff --quiet HEAD -- 2>/dev/null || commit="$commit (with uncommitted changes)"
exec "$VENV/bin/python" scripts/gbdt_reference.py --problem "$problem" --seed "$seed" \
    --tol "$TOL" --dtype "$DTYPE" \
    --md "results/gbdt_reference_$problem.md" --commit "$commit" \
    --odegrud-version "$("$ODEGRUD" --version 2>/dev/null || echo unknown)" \
    --command "scripts/gbdt_reference.sh $problem \"$folds\" $seed" "${cases[@]}"
