#!/usr/bin/env bash
# A variant of GRU-D as the trees' partner (issue 24): trains configs/PROBLEM/stack_grud.yaml
# with the given --set overrides at the study's budget (at most 60 epochs, patience 10, unless
# an override sets them), 5 folds x 3 seeds, seed 0's folds first, and prints the paired
# comparisons with the committed grud, stack_grud and gbdt records
# (experiments/input_transforms/input_transforms_table.py). The stack's neural/ member is the variant GRU-D itself.
# Usage: experiments/stack_variant/stack_variant.sh NAME PROBLEM KEY=VALUE... > experiments/stack_variant/NAME_PROBLEM.md
#   e.g. experiments/stack_variant/stack_variant.sh obs_dropout mortality training.obs_dropout=0.2
#   NAME labels the rows and the run folders; each KEY=VALUE becomes --set KEY=VALUE.
# Environment: ODEGRUD (default target/release/odegrud), OUT (default /tmp/NAME: run folders
#   and caches, never commit them), JOBS (default 2), SEEDS (default "0 1 2"), PHYSIONET_DIR
#   (scripts/common.sh). Finished runs are kept; time: 1 to 3 minutes a run.
set -euo pipefail
cd "$(dirname "$0")/../.."
name=${1:?usage: experiments/stack_variant/stack_variant.sh NAME PROBLEM KEY=VALUE...}
problem=${2:?usage: experiments/stack_variant/stack_variant.sh NAME PROBLEM KEY=VALUE...}
shift 2
[ $# -gt 0 ] || { echo "experiments/stack_variant/stack_variant.sh: give at least one KEY=VALUE override" >&2; exit 2; }
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-/tmp/$name}
JOBS=${JOBS:-2}
SEEDS=${SEEDS:-0 1 2}
source scripts/common.sh
: "${PHYSIONET_DIR:?set PHYSIONET_DIR to the folder of set-a.tar.gz and Outcomes-a.txt}"
mkdir -p "$OUT/$problem"
# The --set flags, NUL-separated in a file: an array cannot be exported to the xargs workers,
# and a value may hold spaces (data.exclude_channels=[a, b]).
SETS_FILE="$OUT/$problem/sets"
{ printf -- '--set\0%s\0' training.epochs=60 training.patience=10; printf -- '--set\0%s\0' "$@"; } > "$SETS_FILE"
export ODEGRUD OUT problem SETS_FILE
train_one() { # FOLD SEED
    local runs="$OUT/$problem/stack" sets
    [ -f "$runs/$problem-stack_grud-fold$1-seed$2/summary.json" ] && return 0
    echo "training $problem fold $1 seed $2" >&2
    mapfile -d '' -t sets < "$SETS_FILE"
    "$ODEGRUD" train --config "configs/$problem/stack_grud.yaml" "${sets[@]}" \
        --out "$runs" --fold "$1" --seed "$2" >/dev/null 2>"$runs.fold$1-seed$2.log"
}
export -f train_one
# One run first: it writes the data cache the others read.
train_one 0 0
for seed in $SEEDS; do for fold in 0 1 2 3 4; do echo "$fold $seed"; done; done | xargs -P "$JOBS" -L1 bash -c 'train_one "$@"' _
# The variant GRU-D alone is each stack's neural/ member.
mkdir -p "$OUT/$problem/neural"
for run in "$OUT/$problem/stack"/*/; do
    [ -f "$run/neural/summary.json" ] && ln -sfn "${run%/}/neural" "$OUT/$problem/neural/$(basename "$run")"
done
what="$*"
table() { python3 experiments/input_transforms/input_transforms_table.py --title "$1" --baseline "$2" --row-label "$3" "results/runs/$problem/$4" "$5=$6"; echo; }
table "GRU-D with $what, $problem (experiments/stack_variant/stack_variant.sh $name $problem $what)" "GRU-D (the study's grud)" "GRU-D" \
    grud "$name" "$OUT/$problem/neural"
table "The stack with that GRU-D against the study's stack_grud" "stack_grud (the study's GRU-D)" "the stack's GRU-D" \
    stack_grud "$name" "$OUT/$problem/stack"
table "The stack with that GRU-D against the trees" "gbdt (the study's trees)" "model" \
    gbdt "stack, GRU-D: $name" "$OUT/$problem/stack"
