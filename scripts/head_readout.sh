#!/usr/bin/env bash
# Does GRU-D close on the trees when its head sees the whole window? (issue 24: the trees'
# lead on mortality comes from admission values and extremes beside the last values,
# docs/gbdt.md.) Trains configs/PROBLEM/stack_grud.yaml with model.neural.readout=READOUT
# (pooled: the head reads the last state, the mean and the maximum of GRU-D's states;
# summary: the last state beside the window's summary statistics of the input; the stack's
# neural/ member is that GRU-D itself) at the study's budget (at most 60 epochs, patience 10),
# 5 folds x 3 seeds, seed 0's folds first, and prints the paired comparisons with the
# committed grud, stack_grud and gbdt records (scripts/input_transforms_table.py).
# Usage: scripts/head_readout.sh READOUT [PROBLEM] > results/READOUT_readout_PROBLEM.md
# Environment: ODEGRUD (default target/release/odegrud), OUT (default /tmp/READOUT_readout: run
#   folders and caches, never commit them), JOBS (default 2), SEEDS (default "0 1 2"),
#   PHYSIONET_DIR (scripts/common.sh). Finished runs are kept; time: 1 to 3 minutes a run.
set -euo pipefail
cd "$(dirname "$0")/.."
readout=${1:?usage: scripts/head_readout.sh pooled|summary [PROBLEM]}
problem=${2:-mortality}
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-/tmp/${readout}_readout}
JOBS=${JOBS:-2}
SEEDS=${SEEDS:-0 1 2}
source scripts/common.sh
: "${PHYSIONET_DIR:?set PHYSIONET_DIR to the folder of set-a.tar.gz and Outcomes-a.txt}"
export ODEGRUD OUT problem readout
train_one() { # FOLD SEED
    local runs="$OUT/$problem/stack"
    [ -f "$runs/$problem-stack_grud-fold$1-seed$2/summary.json" ] && return 0
    echo "training $problem fold $1 seed $2" >&2
    "$ODEGRUD" train --config "configs/$problem/stack_grud.yaml" --set model.neural.readout="$readout" \
        --set training.epochs=60 --set training.patience=10 --out "$runs" --fold "$1" --seed "$2" >/dev/null 2>"$runs.fold$1-seed$2.log"
}
export -f train_one
mkdir -p "$OUT/$problem"
# One run first: it writes the data cache the others read.
train_one 0 0
for seed in $SEEDS; do for fold in 0 1 2 3 4; do echo "$fold $seed"; done; done | xargs -P "$JOBS" -L1 bash -c 'train_one "$@"' _
# The pooled GRU-D alone is each stack's neural/ member.
mkdir -p "$OUT/$problem/neural"
for run in "$OUT/$problem/stack"/*/; do
    [ -f "$run/neural/summary.json" ] && ln -sfn "${run%/}/neural" "$OUT/$problem/neural/$(basename "$run")"
done
table() { python3 scripts/input_transforms_table.py --title "$1" --baseline "$2" --row-label "$3" "results/runs/$problem/$4" "$5=$6"; echo; }
table "GRU-D with the $readout readout, $problem (scripts/head_readout.sh $readout)" "GRU-D (the study's grud: last state)" "GRU-D's readout" \
    grud "readout: $readout" "$OUT/$problem/neural"
table "The stack with the $readout GRU-D against the study's stack_grud" "stack_grud (GRU-D reading its last state)" "the stack's GRU-D" \
    stack_grud "readout: $readout" "$OUT/$problem/stack"
table "The stack with the $readout GRU-D against the trees" "gbdt (the study's trees)" "model" \
    gbdt "stack, GRU-D readout: $readout" "$OUT/$problem/stack"
