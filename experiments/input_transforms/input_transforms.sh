#!/usr/bin/env bash
# Does GRU-D gain from other inputs than z-scores? (issue 24: trees are invariant to monotone
# transforms, z-scores of skewed values are not.) Writes set-a as a long-format card
# (scripts/physionet_to_long.py, mortality only) and two transformed copies:
#   log:  log(1 + value) of the variables whose skewness is above 2 (experiments/input_transforms/log_inputs_card.py);
#   rank: the normal score of each value's rank among the fold's training values, per fold
#         (experiments/input_transforms/rank_inputs_card.py; the fold's split from `odegrud features` on the plain card);
# trains GRU-D with the study's budget (configs/mortality/grud.yaml, at most 60 epochs,
# patience 10) on each, 5 folds x 3 seeds, and prints the paired comparison with the plain
# card, selection metric (validation) first (experiments/input_transforms/input_transforms_table.py). Every card
# prepares to the same folds; only the values differ.
# Usage: experiments/input_transforms/input_transforms.sh > experiments/input_transforms/input_transforms_mortality.md
# Environment: ODEGRUD (default target/release/odegrud), OUT (default /tmp/input_transforms:
#   cards and run folders, PhysioNet data: never commit them), PHYSIONET_DIR (scripts/common.sh).
# Finished runs are kept; time: 45 runs of ~15 to 25 s each on one core, plus ~1 min per rank card.
set -euo pipefail
cd "$(dirname "$0")/../.."
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-/tmp/input_transforms}
source scripts/common.sh
: "${PHYSIONET_DIR:?set PHYSIONET_DIR to the folder of set-a.tar.gz and Outcomes-a.txt}"
card_set=(--set data.problem=card)
if [ ! -f "$OUT/plain/physionet2012.card.yaml" ]; then
    python3 scripts/physionet_to_long.py "$PHYSIONET_DIR/set-a.tar.gz" "$PHYSIONET_DIR/Outcomes-a.txt" "$OUT/plain" >&2
    sed -i 's/^labels: .*/labels: [in_hospital_death]/' "$OUT/plain/physionet2012.card.yaml"
fi
[ -f "$OUT/log/physionet2012.card.yaml" ] || python3 experiments/input_transforms/log_inputs_card.py "$OUT/plain" "$OUT/log" >&2
for fold in 0 1 2 3 4; do
    [ -f "$OUT/rank-fold$fold/physionet2012.card.yaml" ] && continue
    "$ODEGRUD" features --config configs/mortality/gbdt.yaml --set "data.card=$OUT/plain/physionet2012.card.yaml" "${card_set[@]}" \
        --set "output.dir=$OUT/features" --fold "$fold" --out "$OUT/split$fold.csv" >&2
    python3 experiments/input_transforms/rank_inputs_card.py "$OUT/plain" "$OUT/split$fold.csv" "$OUT/rank-fold$fold" >&2
done
card_of() { # VARIANT FOLD
    case $1 in rank) echo "$OUT/rank-fold$2/physionet2012.card.yaml" ;; *) echo "$OUT/$1/physionet2012.card.yaml" ;; esac
}
for variant in plain log rank; do
    for fold in 0 1 2 3 4; do for seed in 0 1 2; do
        runs="$OUT/runs_${variant}_grud"
        [ -f "$runs/card-grud-fold$fold-seed$seed/summary.json" ] && continue
        echo "training $variant fold $fold seed $seed" >&2
        "$ODEGRUD" train --config configs/mortality/grud.yaml --set "data.card=$(card_of "$variant" "$fold")" "${card_set[@]}" \
            --set training.epochs=60 --set training.patience=10 \
            --out "$runs" --fold "$fold" --seed "$seed" >/dev/null
    done; done
done
python3 experiments/input_transforms/input_transforms_table.py "$OUT/runs_plain_grud" "log(1 + value) of the skewed variables=$OUT/runs_log_grud" \
    "rank (normal scores, fitted per training split)=$OUT/runs_rank_grud"
