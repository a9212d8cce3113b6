#!/usr/bin/env bash
# Online trees outside odegrud (LightGBM in Python on YAIB-style per-hour features) against
# odegrud's online GRU-D runs, paired on the same test label rows: see online_trees.py.
# Writes experiments/online_trees/online_trees.md (one row per problem).
#
# Usage: experiments/online_trees/online_trees.sh [PROBLEMS] [ENTRY] [SEEDS]
#          (defaults: "aki_online mortality_online" grud "0 1 2")
#   reads the sequence model's predictions from RUNS (default results/online/runs, the committed
#   copies; or checkpoints/, the run folders of e.g.
#   SEEDS="0 1 2" scripts/reproduce.sh aki_online grud -- --set training.epochs=60 --set training.patience=10)
# Environment: PHYSIONET_DIR, ODEGRUD (default target/release/odegrud), VENV (default .venv-online),
#   RUNS (see above), TREES_CACHE (default checkpoints/online_trees: the boosters' test
#   predictions, named by a hash of their inputs, so a second ENTRY reuses the same trees),
#   OUT (default experiments/online_trees/online_trees.md for grud, online_trees_ENTRY.md else)
# Time: about 40 minutes on 2 busy cores (30 boosters of 100,000 to 150,000 rows, and the bootstrap).
set -euo pipefail
cd "$(dirname "$0")/../.."
problems=${1:-"aki_online mortality_online"}
entry=${2:-grud}
seeds=${3:-"0 1 2"}
source scripts/common.sh
ODEGRUD=${ODEGRUD:-target/release/odegrud}
VENV=${VENV:-.venv-online}
RUNS=${RUNS:-results/online/runs}
export TREES_CACHE=${TREES_CACHE:-checkpoints/online_trees}
[ -x "$ODEGRUD" ] || cargo build --release
[ -x "$VENV/bin/python" ] || { python3 -m venv "$VENV" && "$VENV/bin/pip" install -q lightgbm==4.7.0 numpy; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for k in 0 1 2 3 4; do
  "$ODEGRUD" features --config configs/mortality/gbdt.yaml --fold "$k" --out "$work/fold$k.csv" >/dev/null 2>&1
done
if [ "$entry" = grud ]; then default_out=experiments/online_trees/online_trees.md; else default_out=experiments/online_trees/online_trees_$entry.md; fi
out=${OUT:-$default_out}
{
  echo "# Online trees (LightGBM on per-hour features, in Python) against odegrud's online $entry"
  echo
  echo "Made by \`experiments/online_trees/online_trees.sh \"$problems\" $entry \"$seeds\"\` at $(git rev-parse --short HEAD)"
  echo "($("$ODEGRUD" --version); the $entry runs: \`SEEDS=\"$seeds\" scripts/reproduce.sh PROBLEM $entry -- --set training.epochs=60 --set training.patience=10\`)."
  echo "Both sides untuned (configs/PROBLEM/$entry.yaml; the trees with configs/mortality/gbdt.yaml's"
  echo "parameters), early stopping on the same validation stays, seeds $seeds, the same 5 test folds."
  echo "AUROC and AUPRC over every test label row of the 5 folds (YAIB's convention), the mean over"
  echo "seeds; the difference ($entry minus trees) with a 95% paired bootstrap interval over test stays."
  echo
  echo "| problem | test rows | $entry AUROC | trees AUROC | difference | $entry AUPRC | trees AUPRC | difference |"
  echo "|---|---|---|---|---|---|---|---|"
} > "$out.tmp"
for p in $problems; do
  "$ODEGRUD" labels --config "configs/$p/grud.yaml" --out "$work/labels-$p.csv" >/dev/null 2>&1
  "$VENV/bin/python" experiments/online_trees/online_trees.py "$p" "$PHYSIONET_DIR/set-a.tar.gz" \
    "$work/labels-$p.csv" "$work" "$RUNS" "$entry" "$seeds" >>"$out.tmp" 2>"$work/log-$p.txt"
  cat "$work/log-$p.txt" >&2
  { echo; grep -v "^\[LightGBM\]" "$work/log-$p.txt"; } >>"$out.notes" || true
done
cat "$out.notes" >>"$out.tmp"; rm -f "$out.notes"
mv "$out.tmp" "$out"
cat "$out"
