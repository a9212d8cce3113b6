#!/usr/bin/env bash
# Does the residual stack's GRU-D find more at a smaller learning rate? (issue 24: at the
# study's lr 1e-3 its best validation epoch is 0 to 3, so it may simply step past what the
# trees leave over.) Trains configs/mortality/residual_grud.yaml with the study's budget (at
# most 60 epochs, patience 10) at optimizer.lr 3e-4 and 1e-4, 5 folds x 3 seeds, and prints
# the paired comparison with the committed residual_grud records (lr 1e-3), validation (what
# a choice among the three may read) first (experiments/input_transforms/input_transforms_table.py).
# Usage: experiments/residual_lr/residual_lr.sh > experiments/residual_lr/residual_lr_mortality.md
# Environment: ODEGRUD (default target/release/odegrud), OUT (default /tmp/residual_lr: run
#   folders and caches, never commit them), JOBS (default 2), PHYSIONET_DIR (scripts/common.sh).
# Finished runs are kept; time: 30 runs of 1 to 3 minutes each.
set -euo pipefail
cd "$(dirname "$0")/../.."
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-/tmp/residual_lr}
JOBS=${JOBS:-2}
source scripts/common.sh
: "${PHYSIONET_DIR:?set PHYSIONET_DIR to the folder of set-a.tar.gz and Outcomes-a.txt}"
export ODEGRUD OUT
train_one() { # LR FOLD SEED
    local runs="$OUT/lr$1"
    [ -f "$runs/mortality-residual_grud-fold$2-seed$3/summary.json" ] && return 0
    echo "training lr $1 fold $2 seed $3" >&2
    "$ODEGRUD" train --config configs/mortality/residual_grud.yaml --set "optimizer.lr=$1" \
        --set training.epochs=60 --set training.patience=10 --out "$runs" --fold "$2" --seed "$3" >/dev/null 2>"$runs.fold$2-seed$3.log"
}
export -f train_one
mkdir -p "$OUT"
# One run first: it writes the data cache the others read.
train_one 3e-4 0 0
for lr in 3e-4 1e-4; do for fold in 0 1 2 3 4; do for seed in 0 1 2; do echo "$lr $fold $seed"; done; done; done |
    xargs -P "$JOBS" -L1 bash -c 'train_one "$@"' _
python3 experiments/input_transforms/input_transforms_table.py --title "The residual stack's GRU-D at smaller learning rates, mortality (experiments/residual_lr/residual_lr.sh)" \
    --baseline "lr 1e-3 (the study's residual_grud)" --row-label "GRU-D's learning rate" results/runs/mortality/residual_grud \
    "optimizer.lr 3e-4=$OUT/lr3e-4" "optimizer.lr 1e-4=$OUT/lr1e-4"
